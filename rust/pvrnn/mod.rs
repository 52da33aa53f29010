//! The PV-RNN (paper Sec. 3.1-3.2): parameters, forward pass, free energy, BPTT, Adam, training.
