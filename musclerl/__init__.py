"""musclerl: learning muscle control of human musculoskeletal models under gravity.

Reproduces and extends Iwamoto, Atsumi & Kato (2024), "Antagonistic feedback control of muscle
length changes for efficient involuntary posture stabilization" (Biomimetics 9(10):618).
"""

__version__ = "0.1.0"
