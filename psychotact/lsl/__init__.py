"""Lab Streaming Layer: the session's markers, e-skin and stimulation as LSL streams.

Optional (``pip install 'psychotact[lsl]'``, pylsl). A side channel only: nothing here
may stop stimulation from stopping, lose a trial row or hold up the stimulus path.
``markers`` and ``streams`` are pure; ``outlets`` owns pylsl and the pushing thread.
"""
