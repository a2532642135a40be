# No logger (metrics.json, curve.json and the printed table are written all the same).
