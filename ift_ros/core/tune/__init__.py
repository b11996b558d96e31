"""The core's tune room: the tuners and the campaign: IFT (paper 1), feedforward and ripple (paper 2), the gate,
autotune.
"""
