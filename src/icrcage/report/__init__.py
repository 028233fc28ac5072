"""Report stage: the whole paper. Tables 1-2 and Figures 8-9 are made here; the thesis's published
values of every table live here; and the paper's index lines every regenerated table and figure
of the thesis up with them.

Which package computes which chapter (every one writes its own files; this package only reads
theirs for the index):

* chapter 3.1 (Figures 2-3, partial-cage scores): :mod:`icrcage.cage`;
* chapter 3.2 (Tables 1-2, Figures 8-9): the ICRs of :mod:`icrcage.icr`, the tables and figures here;
* chapter 4.1-4.4 and Appendix D (Figures 10, 13-16, 41, the feature table, the dataset sizes of
  4.5.1): :mod:`icrcage.grasp2d`;
* chapter 4.5 (Tables 6, 7, 11, the comparisons, Figures 17-40): :mod:`icrcage.learn`;
* chapter 4.3 / 4.5.1 and 4.5.4 from the raters' files (Tables 3-5, 8-10, Figure 17 of the
  raters): :mod:`icrcage.survey`; the physics labels D_P (not in the thesis): :mod:`icrcage.physics`.

Modules:

* :mod:`icrcage.report.published` - the thesis's published numbers (package data under ``data/``:
  Tables 1, 2, 6, 7, 11 and the dataset sizes, one reader) and the report's default settings.
* :mod:`icrcage.report.tables` - ``results/tables/table{1,2}.{csv,md}`` from the ``summary.json`` files.
* :mod:`icrcage.report.figures` - ``fig8_<object>.png`` and ``fig9_<object>.png``, rendered off-screen.
* :mod:`icrcage.report.paper` - the paper's index ``results/report/paper.{csv,md}``: every thesis
  table and figure, its status, its files, the published values beside the regenerated ones.
* :mod:`icrcage.report.cli` - ``icrcage tables``, ``icrcage figures`` and ``icrcage report``.

Importing this package is cheap (pandas and matplotlib are imported by the submodules).
"""
