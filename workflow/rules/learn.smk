# Learning grasp quality (thesis 4.5): `icrcage learn ...`, one job per (structure, dataset) or fold.
