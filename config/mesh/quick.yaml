# Mesh section of the quick experiment: three small objects (selected by config/experiment/quick.yaml).
# A separate option because a preset can add keys to `objects` but not remove them.
target_faces: 2000
min_component_fraction: 0.001
objects:
  sphere_s: {source: icosphere, grid: 4, remesh: false}
  sphere_m: {source: icosphere, grid: 8, remesh: false}
  banana: {source: ycb, name: banana, remesh: true}
folders: []
clouds: []
