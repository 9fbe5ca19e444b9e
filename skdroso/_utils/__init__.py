"""Private helpers shared by every layer: docstring templates and image reading.

Nothing here imports another part of skdroso, so any module may use it.
"""
