"""The ``pslam`` command line: argument parsing and printing; experiment logic lives in the packages."""
