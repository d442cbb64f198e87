"""Network descriptions and their compiled kernels: the KAN, the Lb-DNN and Lb-LSTM networks.

Each network is a frozen description (widths, grids, packing of ``θ̂``) over
compiled forward and back-propagation kernels with the ABI of
:mod:`lbkan_fmu.lyapunov`.  Nothing here knows about the control law.
"""
