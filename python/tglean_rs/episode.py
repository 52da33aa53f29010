"""Closed-loop episodes: a planner (or an observing goal inferencer) against the 2D world."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional, Sequence

import numpy as np

from tglean_rs._core import GoalInferencer, Planner, StepResult, _real_array


@dataclass
class Episode:
    """What :func:`run_episode` returns. Arrays are per call (step) unless noted."""

    positions: np.ndarray  # (moves + 1, 2): the start and every position after a move
    observations: np.ndarray  # (calls, sensory dims): what each call observed (a stopping call
    # observes without moving, so calls = moves + 1 then)
    results: List[StepResult] = field(default_factory=list)
    stopped: bool = False  # the stop rule fired (a reach arrived)

    @property
    def goal_x(self) -> np.ndarray:
        """Each call's expected goal x at its current row."""
        return np.array([r.goal_x for r in self.results])

    @property
    def categories(self) -> List[Optional[str]]:
        """Each call's expected category ("reach", "cw", "ccw")."""
        return [r.category for r in self.results]

    @property
    def distal_steps(self) -> np.ndarray:
        """Each call's accepted distal step (1-based global step; NaN: none yet)."""
        return np.array([np.nan if r.distal_step is None else r.distal_step for r in self.results])

    @property
    def evidence_fe(self) -> np.ndarray:
        """Each call's evidence free energy (past rows) of the executed sample."""
        return np.array([r.evidence_fe for r in self.results])

    @property
    def expected_fe(self) -> np.ndarray:
        """Each call's expected free energy (future rows) of the executed sample."""
        return np.array([r.expected_fe for r in self.results])

    @property
    def free_energy(self) -> np.ndarray:
        """Each call's F_plan of the executed sample."""
        return np.array([r.free_energy for r in self.results])

    @property
    def plans(self) -> np.ndarray:
        """Each call's decoded window of the executed sample: (calls, W, dims); (0, 0, 0) when
        no call returned."""
        return np.stack([r.plan for r in self.results]) if self.results else np.zeros((0, 0, 0))

    @property
    def final_position(self) -> np.ndarray:
        """Where the agent ended, (x, y)."""
        return self.positions[-1]


def run_episode(
    agent,
    world,
    goal: Optional[Sequence[float]] = None,
    max_steps: int = 100,
    step_size: float = 0.025,
    trajectory: Optional[np.ndarray] = None,
    callback=None,
    stop: bool = True,
) -> Episode:
    """Runs ``agent`` against ``world`` (a :class:`tglean_rs.worlds.Mobile2D`) from its start.

    - A :class:`Planner` observes (bearing, distance), plans toward ``goal`` (goal x, category)
      and the agent moves ``step_size`` straight toward the plan's next position (the reference's
      plan-following mode), until the stop rule fires or ``max_steps`` calls.
    - A :class:`GoalInferencer` observes an agent that someone else drives: ``trajectory`` (steps,
      2) gives the positions it moves through, from ``trajectory[0]`` (the world is reset
      there, heading north; it resolves contact); one call per step.

    ``callback(step, result)`` runs after every call; it may return False to stop.
    ``stop=False`` ignores the stop rule (cycling goals have no distal step, but a spurious
    marker peak can fire it): the episode then runs ``max_steps`` calls; ``Episode.stopped``
    still tells whether the rule fired. Use it for a Planner with ``ttm > 0`` too: TTM's plans
    raise the distal marker ahead of the arrival, so the stop rule fires before the goal
    (measured on four networks: docs/results-exp1.md, 1D, session 20).

    An exception from a call (a RangeError when the world's observation leaves the network's
    range, NonFiniteError, KeyboardInterrupt on Ctrl-C, or one from ``callback``) propagates
    with the episode so far as its ``.episode`` attribute: the results of the calls that
    returned, the positions reached and every observation taken, the failing call's included.
    """
    from tglean_rs.worlds.mobile2d import from_polar

    if isinstance(agent, Planner):
        if goal is None:
            raise ValueError("a Planner needs a goal (goal x, category)")
        if trajectory is not None:
            raise ValueError("trajectory is for a GoalInferencer (the positions its observed agent "
                             "moves through); a Planner's episode starts at the world's start")
        goal = _real_array(goal, "goal")
        steps = max_steps
    elif isinstance(agent, GoalInferencer):
        if trajectory is None:
            raise ValueError("a GoalInferencer observes a driven agent: give trajectory=(steps, 2) positions")
        trajectory = _real_array(trajectory, "trajectory")
        if trajectory.ndim != 2 or trajectory.shape[1] != 2:
            raise ValueError(f"trajectory must be (steps, 2) positions, got shape {trajectory.shape}")
        steps = min(max_steps, len(trajectory))
    else:
        raise TypeError(f"agent must be a Planner or a GoalInferencer, got {type(agent).__name__}")
    if isinstance(max_steps, (bool, np.bool_)) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ValueError(f"max_steps = {max_steps!r} must be a whole number >= 1")
    if isinstance(step_size, (bool, np.bool_)) or not 0 < step_size <= 1.5:  # NaN too
        raise ValueError(f"step_size = {step_size!r} must be a distance in (0, 1.5]")
    agent.reset()
    if trajectory is None or len(trajectory) == 0:
        world.reset()
    else:  # the observed agent starts where its trajectory does
        world.reset(x=float(trajectory[0, 0]), y=float(trajectory[0, 1]))
    positions = [np.asarray(world.position, dtype=np.float64)]
    observations: List[np.ndarray] = []
    results: List[StepResult] = []
    stopped = False
    dims = len(agent.sensory_dims if isinstance(agent, Planner) else agent.observed_dims)
    try:
        for step in range(steps):
            obs = np.asarray(world.observe(), dtype=np.float64)
            observations.append(obs)
            r = agent.step(obs, goal) if isinstance(agent, Planner) else agent.step(obs)
            results.append(r)
            if callback is not None and callback(step, r) is False:
                break
            if isinstance(agent, Planner):
                if r.stop:
                    stopped = True
                    if stop:
                        break
                if r.next_sensory is None:
                    break
                target = from_polar(r.next_sensory)
            else:
                if step + 1 >= len(trajectory):
                    break
                target = trajectory[step + 1]
            world.step_toward(float(target[0]), float(target[1]), step_size if isinstance(agent, Planner) else 1.0)
            positions.append(np.asarray(world.position, dtype=np.float64))
    except BaseException as e:  # Ctrl-C too: the calls made so far are kept on the exception
        e.episode = _episode(positions, observations, results, stopped, dims)  # type: ignore[attr-defined]
        if hasattr(e, "add_note"):
            e.add_note(f"run_episode: {len(results)} calls were made before this; "
                       "the partial Episode is this exception's .episode")
        raise
    return _episode(positions, observations, results, stopped, dims)


def _episode(positions: list, observations: list, results: list, stopped: bool, dims: int) -> Episode:
    """The episode of what was gathered: observations (calls, ``dims``), also when there are
    none; the list as taken when one has another shape (the failing call's, from a world that
    observes wrongly), so that the error that ends an episode is never replaced by one from
    here."""
    obs = observations
    if all(o.shape == (dims,) for o in observations):
        obs = np.array(observations).reshape(len(observations), dims)
    return Episode(positions=np.array(positions).reshape(len(positions), 2), observations=obs,
                   results=results, stopped=stopped)
