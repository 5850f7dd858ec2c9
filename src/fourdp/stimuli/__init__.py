"""Materials and the stimuli that drive them: what every material supplies
(:mod:`.materials`, the base class plugins subclass) and temperature programmes T(t) for
thermally driven ones (:mod:`.programmes`). The material models themselves are plugins
(``plugins/hydrogel.py``, ``eap.py``, ``smp.py``, …)."""
