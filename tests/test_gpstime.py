import datetime as dt

import numpy as np

from vehnav import gpstime


def test_known_epoch_week_tow():
    # 2010-07-01 00:00:00 GPS is week 1590, day 4 (Thursday) of the week
    t = gpstime.t_gps_s_from_datetime(dt.datetime(2010, 7, 1))
    week, tow = gpstime.week_tow(t)
    assert week == 1590 and tow == 4 * 86400.0
    assert gpstime.datetime_from_t_gps_s(t + 0.25) == dt.datetime(2010, 7, 1, 0, 0, 0, 250000)
    t64 = gpstime.t_gps_s_from_datetime64(np.array(["2010-07-01T00:00:00.25"], dtype="datetime64[ns]"))
    assert t64[0] == t + 0.25
    assert gpstime.t_gps_s_from_week_tow(week, tow) == t
