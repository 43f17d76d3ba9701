"""Simulated logs and their configuration for the post-processing tests."""

import functools


@functools.lru_cache(maxsize=None)
def sim_run(seed: int, duration: float, name: str = "short"):
    from canav.sim.scenario import scenario, simulate
    return simulate(scenario(name, seed=seed, duration=duration))


def config_dict(run) -> dict:
    """The YAML configuration for a simulated run (lever arms, sources, line)."""
    from canav.sim.runconfig import run_config_dict
    return run_config_dict(run, channel="can0")


def write_log(run, path, t0: float = 1.7e9) -> None:
    from canav.sim.runfile import write_candump
    path.parent.mkdir(parents=True, exist_ok=True)
    write_candump(run, path, t_offset=t0)


