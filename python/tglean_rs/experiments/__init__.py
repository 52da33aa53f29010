"""Experiment 1 of the paper (Sec. 4.1) as thin scripts over the API.

- :mod:`~tglean_rs.experiments.exp1a`: generalisation vs number of training goals (Fig. 8);
- :mod:`~tglean_rs.experiments.exp1b`: reaching and cycling plan execution (Table 2, Fig. 10);
- :mod:`~tglean_rs.experiments.exp1c`: goal inference (Figs. 12-14);
- :mod:`~tglean_rs.experiments.exp1d`: travel-time minimisation (Fig. 17);
- :mod:`~tglean_rs.experiments.demo`: the demo (``tglean demo``).

Each ``run(out, quick=False, ...)`` writes CSV + JSON (config, seeds, version, timing), PNG
figures and GIFs into ``out`` and returns its summary.
"""
