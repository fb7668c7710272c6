"""The vacuum chamber's hardware: a Pfeiffer TPG 26x/36x gauge controller over serial (`tpg.py`), a simulated one on
a pty (`sim_gauge.py`), and the gauge node that publishes its readings on `hw/chamber/pressure` (`node.py`)."""
