# Feature-table stage (thesis §4.2-4.4, Appendix D): `icrcage features [key=value ...]`.
# Writes <out_dir>/features.parquet (+ datasets.csv/.md), <objects_dir>/<object>.json and the
# figures fig10_<object>, fig13_linear_mobility, fig14_known_objects, fig15_unknown_objects,
# fig16_ds_histogram, fig41_ds_grasps, fig_smoothing under <figures_dir>. The one place of the
# section's defaults; icrcage.grasp2d.settings.FeaturesSettings checks it. See docs/grasp2d.md.

# Known objects (Figure 14): config/objects2d/<name>.yaml each.
known: [circle, square, diamond, hShape, ring, sShape, bottle, driller, glass, hConcave,
        hConcaveSmall, simpleConcave, vConcaveSmall]
# Unknown objects (Figure 15): silhouettes through OpenCV findContours.
silhouettes:
  skimage: [horse]            # images bundled with scikit-image (skimage.data.<name>)
  folders:                    # folders of binary images: the `first` files sorted by name, or the `files` listed
    # The thesis's ten unknown objects: one MPEG-7 silhouette of each of ten classes, in the
    # repository (data/mpeg7/README.md: source, choice, sha256); a missing file is an error.
    - path: data/mpeg7
      files: [bird-1.gif, bottle-01.gif, cup-1.gif, fish-1.gif, guitar-1.gif, hammer-1.gif,
              jar-1.gif, key-1.gif, spoon-1.gif, teddy-01.gif]
      required: true
  threshold: 0.5              # foreground split, as a fraction of the image's value range
  size: 40.0                  # longer side of the object after scaling (units of the known objects)
  smoothing:                  # against the zig-zag of pixel contours the thesis blames
    enabled: true
    resample_px: 1.0          # arc-length resampling step
    sigma_px: 2.0             # circular Gaussian along the contour
    simplify_px: 0.25         # Douglas-Peucker tolerance afterwards
  max_side: 2048              # longer sides are downscaled to this before the contour is traced
  max_pixels: 400000000       # larger images (from their header) are refused before decoding
contacts:
  n: 100                      # contact points per object (thesis: 100 -> 4,950 grasps)
  offset: 0.5                 # contact 0 at half a spacing after vertex 0
theta_deg: 20.0               # friction-cone half-angle of f_fc, f_id, f_is
directions: 16                # N_d of f_lm and f_a
curvature_radius: 0.2         # f_c neighbourhood, fraction of D_o
icr_radius: 5                 # f_id / f_is: +-5 neighbours, 11 x 11 = 121 pairs
bbox: oriented                # D_o: minimum-area rectangle (rotation invariant) or `axis`
threads: 1                    # ICR engine kernels (100 contacts: one thread is fastest)
max_opening: null             # the hand's opening (object units): contacts farther apart are not in S^0 (f_id, f_is); null = no limit
labels:
  synthetic: true             # D_S of Appendix D (column label_D_S)
  files: []                   # user label CSVs object,i,j,label -> column label_<file stem>
  physics: null               # folder of the physics stage's tables -> column label_D_P (null: none;
                              # the workflow sets it when physics.enabled)
cage_dir: null                # folder of the cage stage's tables -> column f_pc (null: f_pc is NaN;
                              # the workflow sets it when cage.enabled)
out_dir: results/features
objects_dir: results/objects2d
figures_dir: results/figures
figures:
  enabled: true
  dpi: 100
  contacts_objects: null      # Figure 10 for these objects; null: every object
  mobility:                   # Figure 13: grasps (contact indices) and a turn of the object
    - {object: square, i: 12, j: 62, rotate_deg: 0.0}        # centres of the top and bottom edges
    - {object: square, i: 12, j: 62, rotate_deg: 10.0}       # the same, square turned 10 degrees
    - {object: hConcaveSmall, i: 36, j: 86, rotate_deg: 0.0} # the apexes of the two notches
  ds_grasps_per_object: 300   # Figure 41: random subset per object
  smoothing_objects: 4        # fig_smoothing: the first unknown objects
  seed: 0                     # Figure 41's subset
