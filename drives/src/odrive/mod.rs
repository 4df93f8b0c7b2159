//! ODrive CANSimple (firmware 0.6): command ids, frame layouts and the axis state.
