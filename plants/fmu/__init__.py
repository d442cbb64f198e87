"""FMU plants: the plant adapter, the thin FMI binding, model exchange, description checks, archive safety.

``plant`` (:class:`FMUPlant`) sits on ``binding`` (fmpy's ctypes layer, FMI
2.0 or 3.0 chosen once), ``model_exchange`` (the master's fixed-step solver),
``description`` (modelDescription checks, ``fmu info``) and ``archive`` (safe
extraction).
"""
