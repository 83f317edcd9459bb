"""Copy a run's best networks into the package as one of its shipped prior sets."""
