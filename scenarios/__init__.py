"""Scenario files, the runner and command line (``l1wbc``), metrics and figures."""
