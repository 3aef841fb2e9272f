"""File boundaries: CSV with unit-suffixed columns, OpenSim .mot/.sto, atomic writes."""

from kneeopt.io.tables import Table, read_table, write_csv_atomic  # noqa: F401
