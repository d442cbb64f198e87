"""The closed loop: the generic master, its observers, the references and the compiled loops."""
