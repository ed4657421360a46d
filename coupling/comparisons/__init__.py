"""What each scene is compared with (pure-DEM RVE tests, closed forms, classical theories): deviations, plots and
the demos' reports.  The specimens themselves are in :mod:`coupling.scenes`."""
