"""The lip model's equations (Zhou & Wang 2009; docs/model.md).

=====================  ==============================================================
:mod:`.viscoelastic`   one lip region as an underdamped mass-spring system, eqs. 4-12
:mod:`.response`       the exact response to piecewise-constant targets (eq. 5 superposed)
:mod:`.force`          muscle force per mass against speech rate, eqs. 1-3
:mod:`.strategy`       how a speaker trades speed for amplitude as the rate rises
=====================  ==============================================================
"""
