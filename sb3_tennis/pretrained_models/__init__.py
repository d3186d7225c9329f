"""The trained policies shipped with the package, one SB3 .zip each (read by ``sb3_tennis.pretrained``)."""
