"""The grasp survey of thesis §4.3 (Figures 11-12): its plan, web app, rater files and tables."""
