# Mesh stage: results/meshes/<object>.ply (+ .json stats), one per object named here.
#
# source: icosphere (grid: subdivision frequency, 20*grid^2 triangles), cube, ycb (name: YCB object),
# file (path: a mesh file). remesh: true resamples the surface to `target_faces` triangles.
target_faces: 20000           # triangles of every remeshed object (thesis: ~20000)
min_component_fraction: 0.001 # drop connected components with fewer faces than this fraction
objects:
  # Table 2: spheres of growing size (thesis: 320, 1280, 5120 triangles); Sphere of Table 1: 20480.
  sphere_s: {source: icosphere, grid: 4, remesh: false}
  sphere_m: {source: icosphere, grid: 8, remesh: false}
  sphere_l: {source: icosphere, grid: 16, remesh: false}
  sphere: {source: icosphere, grid: 32, remesh: false}
  # Table 1: large everyday objects, remeshed to target_faces.
  cube: {source: cube, remesh: true}
  banana: {source: ycb, name: banana, remesh: true}
  pitcher_base: {source: ycb, name: pitcher_base, remesh: true}
  cup: {source: ycb, name: cup, remesh: true}
  tomato_soup_can: {source: ycb, name: tomato_soup_can, remesh: true}
  mustard_bottle: {source: ycb, name: mustard_bottle, remesh: true}
  bleach_cleanser: {source: ycb, name: bleach_cleanser, remesh: true}
  orange: {source: ycb, name: orange, remesh: true}
  power_drill: {source: ycb, name: power_drill, remesh: true}
folders: []                   # user folders: every mesh file in them becomes an object
clouds: []                    # point clouds (with normals) used as objects
