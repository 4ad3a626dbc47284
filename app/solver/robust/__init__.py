"""Model error and a robust capacity: the scenario set, the robust bound and the robust design loop."""
