"""Scenarios shared by the client tests (tests/test_client_*.py): short, and one that crashes."""

from __future__ import annotations

from cdeform_env import load_scenario

#: six drones of the paper's 2-D plan in 4 s (+ 0.2 s hold, 210 steps): what clients fly.
SHORT = load_scenario("paper-2d", duration=4.0, hold=0.2)

#: four drones 0.3 m above the floor: random velocity actions (PPO's initial exploration)
#: put some into the ground within a few control steps, so episodes have crashed drones.
LOW = load_scenario(
    {
        "name": "low",
        "initial_positions": [[1.0, 1.0, 0.3], [2.0, 1.0, 0.3], [1.0, 2.0, 0.3], [2.0, 2.0, 0.3]],
        "final": {"principal_strains": [1.0, 1.0, 1.0]},
        "duration": 1.5,
        "hold": 0.5,
    }
)
