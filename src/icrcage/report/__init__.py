"""Report stage: the thesis's Tables 1 and 2 and Figures 8 and 9, regenerated from the ICR outputs.

* :mod:`icrcage.report.published` - the thesis's published numbers (package data) and the report's
  default settings (which object is printed beside which published one, which table it goes in).
* :mod:`icrcage.report.tables` - ``results/tables/table{1,2}.{csv,md}`` from the ``summary.json`` files.
* :mod:`icrcage.report.figures` - ``fig8_<object>.png`` and ``fig9_<object>.png``, rendered off-screen.
* :mod:`icrcage.report.cli` - ``icrcage tables`` and ``icrcage figures``.

Importing this package is cheap (pandas and matplotlib are imported by the submodules).
"""
