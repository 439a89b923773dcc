"""The paper's pipeline, apart from the library: the figures' registry, the sweeps, the results
page, Fig. 2, the reach pictures, the longer runs and the export of the shipped policies.

Installed as ``rrcc_torch.trainers.paper``; ``rrcc reproduce`` runs it.
"""
