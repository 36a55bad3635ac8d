"""Test support: the chaos, link-fault, fault-matrix and corrupt-log harnesses the tests run
case by case, each also a report of its own from the repository root:
`.venv/bin/python -m tests.support.chaos` (and `.chaos_links`, `.fault_matrix`,
`.log_chaos`). Tests import them as `support.<name>` (pytest puts tests/ on the path)."""
