# Partial-cage sampling (thesis 3.1): `icrcage cage ...`, one job per object (or shard).
