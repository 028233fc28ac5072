# Learning grasp quality (thesis 4.5): icrcage.learn, `icrcage learn key=value ...`.
enabled: false
