"""Learning grasp quality (thesis §4.5): network structures, training, cross-validation, tables
and figures of the learning stage (``icrcage learn``; see docs/learn.md)."""
