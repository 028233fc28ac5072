# @package _global_
# Everything the thesis reports: 13 objects, thetas 10/15/20, three timed variants, 3 repeats.
# The group defaults (config/<stage>/default.yaml) are the paper's values.
name: paper
