"""Tasks built on simulator + agent + evaluation: the ``-Explore`` Gymnasium environments."""
