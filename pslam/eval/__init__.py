"""Evaluation: SLAM runs, exploration episodes, trajectory and map metrics, prediction hit
rates, tables and figures. Free to import the simulator and the agent.

* :mod:`~pslam.eval.routes` — the route a scripted drive takes, and the loop that drives it;
* :mod:`~pslam.eval.runs` — SLAM over a CARMEN log or a simulated route; :mod:`~pslam.eval.slam_report`
  scores and writes one;
* :mod:`~pslam.eval.episodes` — exploration episodes and their metrics;
* :mod:`~pslam.eval.prediction_runs`, :mod:`~pslam.eval.hitrate`, :mod:`~pslam.eval.exactness`,
  :mod:`~pslam.eval.tables` — the structure predictor's runs, hit rates, registration exactness, tables;
* :mod:`~pslam.eval.metrics` — ATE / RPE, map scores, and the precision / recall / IoU arithmetic;
* :mod:`~pslam.eval.visualize` — map pictures; :mod:`~pslam.eval.sources` — log or world.
"""
