"""tbas-drake: tool-body assimilation (Nabeshima, Lungarella and Kuniyoshi)
as one Drake Diagram. The subpackages follow the model; docs/design.md
maps them."""
