"""Write the README's example inputs (a user's own data), seeded: ``.venv/bin/python data/examples/make_examples.py``.

What it writes (small files, committed; rerunning gives the same bytes):

* ``meshes/torus.ply``: a triangle mesh (a ring 6 cm across, 1,152 triangles), as any scanner or
  CAD export gives one;
* ``clouds/egg.ply``: an oriented point cloud (3,000 points with outward normals on an ellipsoid,
  axes 3 x 2 x 2 cm), as a depth camera's fused scan gives one;
* ``silhouettes/wrench.png``: a binary image of a flat object (an open-end wrench);
* ``labels/D_example.csv``: a label file in the format of ``features.labels.files``
  (``object,i,j,label``): 60 grasps of the square and 60 of the circle, each rated by a simple
  rule, not by a person — the grasp's f_hfc (how well its two normals oppose) rounded to the
  survey's five steps 0, 0.25, 0.5, 0.75, 1. It only shows the format and the path a label file
  takes through the pipeline.

The example polygon is ``config/objects2d/tee.yaml`` (known objects are read from the config tree).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SEED = 0


def torus(path: Path) -> None:
    """A torus, major radius 2.25 cm, minor 0.75 cm, 48 x 12 quads split in two."""
    import trimesh

    from icrcage.mesh.io import write_ply

    mesh = trimesh.creation.torus(major_radius=0.0225, minor_radius=0.0075,
                                  major_sections=48, minor_sections=12)
    write_ply(path, np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64))


def egg_cloud(path: Path, count: int = 3000) -> None:
    """``count`` seeded points on an ellipsoid (semi-axes 1.5, 1, 1 cm) with outward unit normals."""
    import open3d as o3d

    axes = np.array([0.015, 0.010, 0.010])
    rng = np.random.default_rng(SEED)
    directions = rng.normal(size=(count, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points = directions * axes
    normals = points / axes**2  # the gradient of sum((x / a)^2)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.normals = o3d.utility.Vector3dVector(normals)
    o3d.io.write_point_cloud(str(path), cloud, write_ascii=False)


def wrench_image(path: Path, size: int = 240) -> None:
    """A black open-end wrench on white: a handle bar and a round head with a slot."""
    from PIL import Image, ImageDraw

    image = Image.new("L", (size, size), 255)
    draw = ImageDraw.Draw(image)
    draw.rounded_rectangle((20, 105, 160, 135), radius=12, fill=0)  # handle
    draw.ellipse((130, 70, 220, 170), fill=0)                        # head
    draw.rectangle((185, 103, 240, 137), fill=255)                  # the jaw's opening
    image.convert("1").save(path, optimize=True)


def example_labels(path: Path, per_object: int = 60) -> None:
    """``per_object`` seeded grasps of the square and the circle, labelled by their f_hfc."""
    import shapely

    from icrcage.grasp2d.contacts import contact_points, grasp_pairs
    from icrcage.grasp2d.features import compute_features
    from icrcage.grasp2d.objects import load_known

    from icrcage.config import section_defaults

    n = section_defaults("features")["contacts"]["n"]  # 100, the feature table's contacts
    rng = np.random.default_rng(SEED)
    rows = ["object,i,j,label"]
    for obj in load_known(["square", "circle"], HERE.parents[1] / "config" / "objects2d"):
        contacts = contact_points(obj.vertices, n, name=obj.name)
        i, j = grasp_pairs(contacts.n)
        pick = np.sort(rng.choice(i.size, per_object, replace=False))
        table = compute_features(shapely.Polygon(obj.vertices), contacts, pairs=(i[pick], j[pick]))
        labels = np.round(table["f_hfc"] * 4) / 4
        rows += [f"{obj.name},{a},{b},{q:g}" for a, b, q in zip(table["i"], table["j"], labels)]
    path.write_text("\n".join(rows) + "\n")


def main() -> None:
    for folder in ("meshes", "clouds", "silhouettes", "labels"):
        (HERE / folder).mkdir(exist_ok=True)
    torus(HERE / "meshes" / "torus.ply")
    egg_cloud(HERE / "clouds" / "egg.ply")
    wrench_image(HERE / "silhouettes" / "wrench.png")
    example_labels(HERE / "labels" / "D_example.csv")


if __name__ == "__main__":
    main()
