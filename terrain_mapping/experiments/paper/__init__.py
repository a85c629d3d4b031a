"""The paper's own experiments, reproduced: Tables 5, 6, 7 and 9 of Lee & Jung (2025), and their prose.

``published`` holds the paper's numbers as printed, for every table to be shown beside them; ``table5``
… ``table9`` run the experiments (``nested_tap`` is Table 5's view inside the nested refinement);
``prose_gmm`` and ``prose_maps`` write the claims of docs/results.md from their results.
"""

__all__: list[str] = []
