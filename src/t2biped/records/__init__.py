"""Run records and their files: the record (every signal of every sample of one run), its ``.npz`` file, the
safe-write helpers every writer uses, and the metrics recomputed from a record.

No re-exports: import the module you need (``from t2biped.records.run_files import load_run``), so that
importing one of them never loads the others.
"""
