# Report stage: results/tables/table{1,2}.{csv,md} (icrcage tables) and
# results/figures/fig8_<object>.png, fig9_<object>.png (icrcage figures).
# The one place of the section's defaults (schema: icrcage.report.settings.ReportSettings;
# icrcage.report.published.report_cfg merges a partial section over them).

# variant role -> folder name under results/icr/<object>/theta<theta>/ (see icr.timing.backends)
variants:
  reference: reference-t1
  cpu_t1: cpu-t1
  cpu_t2: cpu-t2
  cuda: cuda-t1
# output table -> title and objects; "*" = every summarised object that no other table names
tables:
  table1:
    title: Result and runtime comparison for large objects
    objects: "*"
  table2:
    title: Result and runtime comparison for spherical objects with vary size
    objects: [sphere_s, sphere_m, sphere_l]
# our object -> the published object printed beside it (same_object: the thesis's own shape;
# otherwise a YCB stand-in for the thesis's KIT/Artec scan named by origin); null: none
analogues:
  sphere_s: {published: Sphere S, same_object: true, origin: Blender}
  sphere_m: {published: Sphere M, same_object: true, origin: Blender}
  sphere_l: {published: Sphere L, same_object: true, origin: Blender}
  sphere: {published: Sphere, same_object: true, origin: Blender}
  cube: {published: Cube, same_object: true, origin: Blender}
  banana: {published: Banana, same_object: false, origin: Artec}
  orange: {published: Melon, same_object: false, origin: Artec}
  pitcher_base: {published: Pitcher, same_object: false, origin: KIT}
  cup: {published: Cup, same_object: false, origin: KIT}
  tomato_soup_can: {published: Tin, same_object: false, origin: KIT}
  mustard_bottle: {published: Shower Gel, same_object: false, origin: KIT}
  bleach_cleanser: {published: Deodorant, same_object: false, origin: KIT}
  power_drill: null
# figures 8 and 9
figures:
  objects: null             # objects drawn; null = every ICR object
  width_px: 1600
  height_px: 800
  dpi: 100
  mesh_alpha: 0.12
  region_alpha: 0.95
  elev_deg: 20.0
  azim_offset_deg: 50.0
# where `icrcage tables` / `icrcage figures` write (the Snakefile's rules name their own paths)
tables_dir: results/tables
figures_dir: results/figures
# where `icrcage report` writes the paper's index paper.{csv,md} (every thesis table and figure)
paper_dir: results/report
