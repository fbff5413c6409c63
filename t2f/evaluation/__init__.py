"""Evaluation harness: how well the generator obeys its conditions and how natural it is.

vae              the motion VAE (feature extractor)
fid              windows from DogMotion clips, encoder features, Frechet distance
motion_matching  the Walk-the-Dog-protocol baseline (root from the human, pose by matching)
reconstruct      the generator driven by a real dog clip's own conditions
transfer         behaviour checks of retargeted human clips, per category
table            the paper's Table 3: rows, ratios, markdown, plot
results          the results page (docs/RESULTS.md) from the measured JSON files
The commands (t2f-eval ...) are in t2f.cli; nothing here parses arguments.
"""
