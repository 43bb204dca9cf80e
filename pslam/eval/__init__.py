"""Evaluation: SLAM runs, exploration episodes, trajectory and map metrics, prediction hit
rates, tables and figures. Free to import the simulator and the agent."""
