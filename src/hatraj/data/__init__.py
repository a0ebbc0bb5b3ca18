"""Data layer: human scenes (capsules, goal pose), OMPL planning (:mod:`.ompl_planning`),
path resampling, trajectory metrics, the dataset generator and its Parquet splits."""
