"""Analysis of trial logs: loading, metrics, tables, figures, report, BIDS export."""
