# Report stage: results/tables/table{1,2}.{csv,md} (icrcage tables) and
# results/figures/fig8_<object>.png, fig9_<object>.png (icrcage figures).
tables:
  table1:                   # thesis Table 1: large objects
    objects: [banana, cube, cup, pitcher_base, tomato_soup_can, mustard_bottle, bleach_cleanser,
              orange, power_drill, sphere]
  table2:                   # thesis Table 2: spheres of growing size
    objects: [sphere_s, sphere_m, sphere_l]
figures:
  objects: null             # objects with figures 8 and 9; null = every ICR object
  dpi: 150
