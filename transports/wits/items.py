"""The WITS dictionary items this project reads and writes, by record and item number.

Source: the WITS dictionary as mwdstd's ``mwdstdwits`` carries it (``src/wits-dictionary.ts``,
https://github.com/mwdstd/mwdstdwits): keys ``RRII`` (record, item), with the description,
mnemonic and metric / imperial units quoted beside each number here. Only the facts (numbers,
names, units) are taken, not the code. ``docs/project/wits.md`` lists the same items for users.
"""

from __future__ import annotations

# record 01, "general time-based"
TIME_BASED = 1
DATE = 5  # 0105 Date, DATE (YYMMDD)
TIME = 6  # 0106 Time, TIME (HHMMSS)
BIT_DEPTH_MEAS = 8  # 0108 Depth Bit (meas), DEPTBITM, M / F
HOLE_DEPTH_MEAS = 10  # 0110 Depth Hole (meas), DEPTMEAS, M / F

# record 07, "survey / directional"
SURVEY = 7
SURVEY_DATE = 5  # 0705 Date, DATE (YYMMDD)
SURVEY_TIME = 6  # 0706 Time, TIME (HHMMSS)
SURVEY_DEPTH_MEAS = 8  # 0708 Depth Svy/reading (meas), DEPTSVYM, M / F
SURVEY_INC = 13  # 0713 Svy Inclination, SVYINC, DEG
SURVEY_AZI_CORRECTED = 15  # 0715 Svy Azimuth (corrected), SVYAZC, DEG
SURVEY_MTF = 16  # 0716 Svy Magnetic Toolface, SVYMTF, DEG
SURVEY_GTF = 17  # 0717 Svy Gravity Toolface, SVYGTF, DEG

FT_M = 0.3048  # one foot, m (--wits-units ft)
