"""Calibration beyond the design loop: a free-swelling law fitted to a measured strain
history (:mod:`.fitstrain`), and a calibration's scatter carried through to a designed
part's metric (:mod:`.uncertainty`). A calibration that is itself an inverse design (the
paper's Step 1) is a design file: :mod:`fourdp.design`."""
