# Partial-cage sampling (thesis 3.1): icrcage.cage, `icrcage cage key=value ...`.
enabled: false
