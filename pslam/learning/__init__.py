"""Learned exploration: training goal-selection policies (``training``), evaluating them against
the frontier explorers (``evaluation``), learning curves (``curves``). Built on ``pslam.tasks``;
needs the ``rl`` extra (stable-baselines3, sb3-contrib, TensorBoard)."""
