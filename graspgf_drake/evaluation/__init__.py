"""The paper's evaluation protocol on plain data: episode plans, observation noise, the per-episode
results file, statistics, the paper's numbers and the report writer. The runner that simulates the
episodes is the entry point :mod:`graspgf_drake.evaluate`."""
