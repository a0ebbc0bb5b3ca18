"""Tracking layer: MLflow runs of the stages (:mod:`.runs`) and the planner as an MLflow
pyfunc model (:mod:`.pyfunc`). MLflow is imported only here and in the pipeline scripts."""
