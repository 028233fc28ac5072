# Mesh section of the quick experiment (config/experiment/quick.yaml): sphere_s, sphere_m and
# banana remeshed to 2000 triangles. The other objects of the default option are switched off
# (an object set to null is skipped).
defaults:
  - default
  - _self_

target_faces: 2000
objects:
  sphere_l: null
  sphere: null
  cube: null
  pitcher_base: null
  cup: null
  tomato_soup_can: null
  mustard_bottle: null
  bleach_cleanser: null
  orange: null
  power_drill: null
