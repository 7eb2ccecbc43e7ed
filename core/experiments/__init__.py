"""Experiment tables: one of the paper's tables as a small TOML file, and its results.

A table file names the data (``--data``, ``--persons``), the iteration budget, the seeds,
the evaluation settings, and the rows (a name, a ``--model`` and extra ``train`` flags,
and the paper's numbers for that row). Three modules, none of which starts a process
(`cli/experiment.py` schedules them):

- `table_file`: reads and checks such a file (`load_table` → `TableConfig`) and builds
  each (row, seed) run's ``main.py train`` and ``main.py evaluate`` command lines and
  hashes;
- `run_folders`: what a run folder holds (`run_state`), its lock, costs and stamped
  report, and the results folder a finished run is copied to (`archive_run`);
- `tabulation`: the reports aggregated over seeds (`aggregate`: mean, sample standard
  deviation, n), the paper's orderings read against them and the Markdown
  (`table_markdown`).

Run folders are shared between tables: ``RUNS/<data>-<P>p/<model>-<id>/seed<k>/``, where
``<id>`` hashes what the training depends on (data, persons, model, flags), so that a row
that two tables hold (the complete model of Tables 1 and 3, of Tables 2, 4 and 5) is trained
once. A folder holds the train command's files, plus ``experiment.json`` (the training
settings and hash), ``experiment.lock`` while a runner works on it, and one
``evaluation-<id>.json`` per set of evaluation settings (the evaluate report, stamped under
``"experiment"`` with the training and evaluation hashes and the budget).

Run folders are a cache (gitignored, lost with the machine); what a finished run leaves for
the record is its *results folder*, ``RESULTS/<data>-<P>p/<model>-<id>/seed<k>/``
(committed: `archive_run`): the stamped evaluation report, the cost records, the training
marker and ``metrics.jsonl``. A run whose stamped report is there counts as done whether or
not its run folder still exists, so a table is never retrained because a machine was.
"""
